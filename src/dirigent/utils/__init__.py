"""Small shared helpers: dataclass CLIs, atomic files, progress bars, devices."""
