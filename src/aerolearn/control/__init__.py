"""aerolearn.control."""
