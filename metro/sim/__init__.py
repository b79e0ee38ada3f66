"""The simulated cell: cameras with distortion, boards, artefacts; known ground truth.

Deterministic from a seed (pass ``np.random.Generator``); no global random state.
"""
