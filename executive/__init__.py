"""The grasp executive: CLI, tick loop, tree-file loading, instruction channels and events.

``executive.behaviours`` holds the tree's leaves; ``executive.commands`` one
module per ``executive`` sub-command.
"""
