"""focalnav.systems (filled in by later issues)."""
