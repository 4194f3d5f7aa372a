# No feature filter: the controller sees the perception's features as they are (the default).
name: none
