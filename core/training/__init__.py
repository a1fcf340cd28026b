"""Training the pose prior on the training subjects (``posetrace train``, ``train-grid``)."""
