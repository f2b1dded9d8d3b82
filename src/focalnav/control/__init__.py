"""focalnav.control (filled in by later issues)."""
