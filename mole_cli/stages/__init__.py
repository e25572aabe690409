"""The pipeline's stages, one per CLI command: each resolves settings, calls learning / online /
planning on a task, and writes through io.

``rollouts`` (the shared simulate-and-record loop), ``models`` (shipped model files and model
sizes), ``collect``, ``metatrain`` (the MBRL loop with MAML), ``trial``, ``compare``, ``bench``.
"""
