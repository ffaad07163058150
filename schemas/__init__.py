"""Arrow schemas of the files the jobs write, with their field names, in one place."""
