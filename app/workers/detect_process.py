"""The detection process of the window (``python -m app.workers.detect_process``): reads one JSON
request per line on stdin (``{"id": ..., "path": ...}``), detects every person in the
photo with :class:`core.photo.detect.BlazePose` and writes one JSON line per request on stdout
(``{"id", "people": [...], "chosen": index or null, "why": text}`` or ``{"id", "error":
message}``): every person (for Pick the detected person), the one an annotator means
(:func:`core.photo.find.find_person`) and why. A pick (``"at": [x, y]`` and the
``"people"`` found before) answers the person at that pixel
(:func:`core.photo.find.person_at`; ``"current"``: the index of the person the photo has,
whom the pick replaces), added to the people when they were missed, with ``"at"``
repeated. A separate process so
that MediaPipe (1-2 s to import, 0.3-3 s per photo) never holds the GUI thread."""

from __future__ import annotations

import json
import os
import sys


def main() -> int:
    os.environ.setdefault("GLOG_minloglevel", "2")
    out = sys.stdout
    sys.stdout = sys.stderr  # anything MediaPipe prints stays off the reply channel
    from core.errors import PosetraceError
    from core.photo.detect import BlazePose, person_from_dict, read_rgb
    from core.photo.find import Found, at_pixel, find_person

    det = BlazePose()
    for line in sys.stdin:
        try:
            req = json.loads(line)
            rgb = read_rgb(req["path"])
            if "at" in req:  # a pick: the person at the click (the people found sent back)
                known = [person_from_dict(d) for d in req.get("people", [])]
                k = req.get("current")
                current = known[k] if isinstance(k, int) and 0 <= k < len(known) else None
                found = at_pixel(det, rgb, tuple(req["at"]), Found(None, known, ""), current)
            else:
                found = find_person(det, rgb, every=True)
            chosen = next((k for k, p in enumerate(found.people) if p is found.person), None)
            reply = {
                "id": req["id"],
                "people": [p.to_dict() for p in found.people],
                "chosen": chosen,
                "why": found.why,
            } | ({"at": req["at"]} if "at" in req else {})
        except PosetraceError as exc:
            reply = {"id": req.get("id"), "error": str(exc)}
        except Exception as exc:  # keep serving: one bad photo is not the end
            reply = {"id": None, "error": f"{type(exc).__name__}: {exc}"}
        out.write(json.dumps(reply) + "\n")
        out.flush()
    det.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
