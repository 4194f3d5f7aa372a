"""Files on disk, the bottom room of the experiment layer: atomic writes and checked reads (:mod:`.files`), run
directories that are refused, locked and never deleted (:mod:`.run_directory`), and nested arrays as ``.npz``
(:mod:`.array_tree`)."""
