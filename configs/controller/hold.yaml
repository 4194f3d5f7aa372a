# Null baseline: zero joint velocity.
name: hold
