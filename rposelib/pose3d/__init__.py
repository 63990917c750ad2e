"""The 3D stages: lifting, people (acceptance, fills), limb prior, regressors, pairs, training.

See README's map of the code. Import submodules by their full path.
"""
