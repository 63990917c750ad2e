"""The 3D stages: lifting, people (acceptance, fills), limb prior, regressors, pairs, training.

Also :mod:`rposelib.pose3d.analysis`, the lifting error analysis of notebook 02.

See README's map of the code. Import submodules by their full path.
"""
