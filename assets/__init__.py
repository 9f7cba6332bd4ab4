"""Assets: scenario presets and trained policies."""
