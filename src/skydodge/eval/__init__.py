"""Evaluation: metrics, runners, reports and videos."""
