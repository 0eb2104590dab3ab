"""The failure predictor: the only package that imports torch (and only in ``model``, ``io``,
``train``, ``evaluate`` and ``stream``; ``config``, ``dataset``, ``decision``, ``card`` and
``synthetic`` are numpy-only, so the replay loop and the UI can use them without torch).

Modules: ``config`` (settings dataclasses), ``dataset`` (normalisation, NaN rule, held-out split,
augmentation), ``model`` (the paper's LSTM and ``Predictor``), ``io`` (weights-only files),
``train`` (``train_model``), ``evaluate`` (accuracy by data length), ``stream``
(``StreamingPredictor``, one step per sample), ``decision`` (the paper's decision filter),
``card`` (the model card), ``synthetic`` (labelled test data).

Nothing is imported here, so ``import teachtool.predict.decision`` stays torch-free.
"""
