"""Photos: checked image decoding, keypoint files, BlazePose detection, stick-figure pictures."""
