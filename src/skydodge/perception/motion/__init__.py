"""The small-target detector of the detect-and-avoid cameras: contrast, then motion, on a CPU.

A 2448 × 2048 frame at 10 Hz is 50 million pixels a second, and an aircraft 2 km out covers
two or three of them. No CNN that sees every pixel runs that fast on a small UAV's two cores
(the single-frame network of ``saliency/`` manages 0.37 frames/s there), and no single frame
tells a 2-px aircraft from a 2-px speck of ground. So the detector has two stages:

1. *Proposals* (``proposals.py``): the whole frame, every frame, at a few OpenCV operations per
   pixel: the grey image's local contrast (white and black top-hats) on a pyramid of binned
   copies (targets of one to a few pixels at full resolution, larger ones at coarser levels),
   and its strongest local maxima. Cheap, and it misses nothing with contrast; it cannot tell
   a target from clutter.
2. *Verification* (``network.py``): a small fully convolutional network on a patch around each
   proposal, which sees the patch now and the same patch in the two previous frames warped
   onto it by the camera's rotation (``stabilise.py``: the ownship's attitude, which a UAV
   knows every frame). Static clutter (a cloud's edge, a ridge, a road far off) stands still
   in the stabilised patches and ground clutter slides with the ground; a target moves in its
   own way, and grows. It answers a mask (the target's pixels: the obstacle state's ``O``
   and centre) and a score.

``detector.py`` runs both for N encounters and hands the tracker its candidates; ``data.py``
renders the training sequences and ``train.py`` fits the network. Input is greyscale
(an RGB frame is converted), so the same detector runs on visible and infrared cameras.
"""
