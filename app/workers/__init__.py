"""What runs beside the GUI thread: the search, drag and detection processes, the render thread."""
