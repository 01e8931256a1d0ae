"""BatchNorm folded into the convolution before it, for inference.

The grasp network, the detector and the shape classifier each register every BatchNorm right after the
convolution whose output it normalises; ``fold_batchnorm`` relies on that order, and each network's tests
check that its folded copy gives the trained network's outputs.
"""
from __future__ import annotations

import copy
from typing import TypeVar

from torch import nn
from torch.nn.utils.fusion import fuse_conv_bn_eval

Model = TypeVar("Model", bound=nn.Module)


def fold_batchnorm(model: Model) -> Model:
    """A copy of ``model`` in eval mode with every BatchNorm2d folded into the convolution registered just before
    it: the same outputs to float rounding, one pass fewer over each feature map."""
    folded = copy.deepcopy(model).eval()
    for module in list(folded.modules()):
        children = list(module.named_children())
        for (conv_name, conv), (bn_name, bn) in zip(children, children[1:]):
            if isinstance(conv, (nn.Conv2d, nn.ConvTranspose2d)) and isinstance(bn, nn.BatchNorm2d):
                setattr(module, conv_name, fuse_conv_bn_eval(conv, bn, transpose=isinstance(conv, nn.ConvTranspose2d)))
                setattr(module, bn_name, nn.Identity())
    return folded
