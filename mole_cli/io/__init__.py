"""Files: everything read or written, in formats any tool opens (docs/FORMATS.md).

``checkpoint`` (models as safetensors with their training settings), ``rollouts`` (collected
transitions as Parquet), ``run_mcap`` and ``run_parquet`` (a trial's streams), ``artefacts``
(one trial's output folder, written atomically), ``inspect`` (what `mole info` reports).
"""
