"""Motion from other skeletons onto the character, and the character written as other skeletons."""
