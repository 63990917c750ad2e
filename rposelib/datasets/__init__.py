"""rposelib.datasets (see README's map of the code). Import submodules by their full path.

Readers: :mod:`~rposelib.datasets.itop` (ITOP h5 pairs), :mod:`~rposelib.datasets.panoptic`
(CMU Panoptic Kinect sequences), :mod:`~rposelib.datasets.utd` (UTD-MHAD Kinect v1 ``.mat``
sequences), :mod:`~rposelib.datasets.files` (single depth files),
:mod:`~rposelib.datasets.realsense` (RealSense recordings and live cameras),
:mod:`~rposelib.datasets.shards` (synthetic shards); :mod:`~rposelib.datasets.inspect`
summarises any of them (``rpose inspect``) and :mod:`~rposelib.datasets.sources` opens
any of them as one stream of frames (``rpose run``).
"""
