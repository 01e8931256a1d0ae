"""Offline work on perception's networks: rendering and labelling data sets, training, pruning, and reading the
public grasp data sets for evaluation. Nothing here runs in the grasp cycle; it reuses the simulation
(hardware.sim) and the motion code (motion.execution) instead of copies of them.

- ``grasp_data``: render scenes, label antipodal grasps, check labels by simulated pick trials.
- ``grasp_training``: train and evaluate the GR-ConvNet grasp network.
- ``detector_data`` / ``detector_training``: render detection data sets, train the detector.
- ``pruning``: structured pruning of the detector (torch-pruning).
- ``datasets``: Cornell and Jacquard readers for ``executive evaluate-grasps``.
- ``devices``: checkpoints written as CPU tensors, whatever device trained them.
"""
