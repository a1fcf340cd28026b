"""The pose database built from motion-capture folders: clips, subjects, the shipped character."""
