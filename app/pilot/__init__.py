"""Pilots: simulated participants taking part in a live study over HTTP, and the pilot's report."""
