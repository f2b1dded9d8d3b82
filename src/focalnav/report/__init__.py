"""focalnav.report (filled in by later issues)."""
