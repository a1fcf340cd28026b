"""Motion-capture file formats, one reader/writer module each: ASF, AMC, BVH, and where files are read from."""
