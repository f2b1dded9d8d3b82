"""The HTML report of a run folder: ``report.html`` (and ``results.csv``) built from its
``results.sqlite`` alone, see :func:`focalnav.report.html.write_report`.
"""
