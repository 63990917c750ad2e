"""Files in the exact layouts of the real datasets, and small frames with known joints.

:mod:`rposelib.testing.layouts` writes frames as an ITOP h5 pair, a CMU
Panoptic Kinect sequence or single depth files, so the readers (and every
command built on them) can be tried without downloading a dataset (notebook
00 does); the project's tests use the same writers for their fixtures.
Nothing in the method imports this package.
"""
