"""Promptable segmentation of one object in an RGB-D frame, without learned weights.

A click becomes a ``PointPrompt(u, v)``, a detector box a ``BoxPrompt(u0, v0, u1, v1)``;
``segment(frame, prompt)`` returns the ``TargetMask`` of that one object.

The method works on geometry and colour (it stands in for the seed paper's MobileSAMv2,
whose weights cannot be had here):

1. Height of every pixel above the support plane: the table z = 0 of the robot base
   frame seen through ``frame.T_base_camera``; when that plane does not carry the scene
   (an image without a known camera pose, e.g. Cornell), a RANSAC plane fit on the depth.
2. Foreground = higher than the depth noise above the plane.
3. A pixel graph over the foreground whose links join 4-neighbours that are depth-continuous
   and colour-similar, with creases (height dips between two rounded objects that touch) cut
   out; its components are "parts": pieces of surface of one colour without depth steps.
4. Parts are merged into objects: a neighbouring part joins when its chromaticity matches
   (shading changes brightness, not chromaticity), their boundary is partly depth-continuous,
   and it is neither well above behind a depth step (an object standing on this one), nor a
   steep wall reached by climbing (the side of such an object), nor a large surface well below
   (the object underneath). A print on the object (a stripe, a spot, a label) joins when much of
   its outline borders the object without a depth step, and so do the rest of the object's
   "sheet" (its depth-continuous surface, colour ignored) where it continues the object smoothly:
   a texture's pieces too small or too broken to be prints. A click on a print, level with the
   larger part around it, means the object it is printed on. Pieces of the object split apart
   by something standing on it, or by a gap of a pixel or two, are joined when they lie at the
   object's height; for a box prompt, same-coloured parts at that height inside the box join
   as well. Objects of one colour that touch over a narrow neck are split at the neck.
5. Point prompt: the object of the clicked part, less any object-sized piece that the gap rule
   joined across table (a look-alike lying beside it, as in a cluttered scene). A click inside a
   cup, a bowl or an open box finds its floor, which the rim encloses: when the object around it
   encloses it, stands above it and has its colour, the prompt means the whole container. Box prompt: of
   the objects of the parts with most pixels in the box, the one whose extent matches the box best, or,
   when the prompt carries a detector's votes, of those that fit in the box the one they favour.
   Side walls, steep in the image and therefore cut from the top by the continuity test, are taken
   back when they lie under the object's footprint on the plane and not above its highest point.
6. Small holes (sensor holes, noise) are filled, and so is a hole that stands above the table but
   below the mask, in its colour (a cup's inside seen from its rim; a tape's inside shows the table,
   something standing on the object is higher), the mask is brought back to camera
   resolution, where its pixels that lie on the table in the camera's own depth are dropped
   (the working resolution blurs the outline by a pixel or two), and the score rates how much
   of the mask boundary lies on real edges and how compact the mask is. The mask's pixels that
   its top encloses and that lie below it (a container's floor) are its ``inside``, which the grasp
   correction keeps its grasps off.

``segment_objects(frame)`` (``Segmenter.objects``) prompts every object in view in turn, for category
mode's shape search.

The work is done at a reduced resolution (``SegmentationParams.scale``) to stay within a
few milliseconds on a small CPU.

Where each step lives: ``inputs`` (the prompts, the parameters and the checks on them), ``scene``
(steps 1-2: the support plane, the heights, the foreground), ``parts`` (step 3), ``growth`` with
``separation`` (step 4), ``point``, ``container`` and ``box`` (step 5, with the side walls in
``walls``), ``finishing`` (step 6, whose container insides are ``container``'s too), and ``segmenter``,
which runs them in this order; ``region`` is the working-resolution mask they pass on.
"""
from perception.segmentation.inputs import BoxPrompt, PointPrompt, SegmentationParams
from perception.segmentation.segmenter import Segmenter, segment, segment_objects

__all__ = ["BoxPrompt", "PointPrompt", "SegmentationParams", "Segmenter", "segment", "segment_objects"]
