"""focalnav.world (filled in by later issues)."""
