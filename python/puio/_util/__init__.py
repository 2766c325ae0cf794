"""Private helpers shared by every subpackage: argument validation, atomic files, memory checks,
progress bars. Nothing here is public API."""
