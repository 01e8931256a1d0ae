"""The tree files (BehaviorTree.CPP v4 XML), installed with the package so that any install finds them.

``grasp_cycle.xml`` is the default cycle, ``grasp_cycle_no_correction.xml`` the same cycle without the
correction stage (the paper's ablation). ``executive.tree_loading.packaged_tree(name)`` gives the path.
"""
