"""MOLe on any regression stream whose regime changes: tables in, the trial artefact contract out."""
