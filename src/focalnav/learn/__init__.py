"""focalnav.learn (filled in by later issues)."""
