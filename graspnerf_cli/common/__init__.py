"""Pieces every stage shares: errors, atomic writes, fingerprints, run folders, progress."""
