"""The limits every reader enforces, in one place (documented in ``docs/limits.md``).

A file past a limit is refused with the area's error naming the file and the field,
before the work it would cost is done: a small file must never take gigabytes or
minutes. The values are far above anything real (the largest member of the CMU
archives is 4 MB, a session field is nested 9 levels deep), so only damaged or
hostile files meet them.
"""

from __future__ import annotations

# --- JSON (constraint sets, sessions, keypoints, model metadata) ----------------------
#: Largest JSON file read (bytes).
MAX_JSON_BYTES = 256 * 2**20
#: Deepest nesting of arrays and objects.
MAX_JSON_DEPTH = 100
#: Largest magnitude of a JSON number; NaN and Infinity are not JSON.
MAX_JSON_NUMBER = 1e15

# --- numbers on load --------------------------------------------------------------------
#: A constraint's sigma must be at least this fraction of its type's default sigma
#: (2 px -> 0.002 px, 1 cm -> 0.01 mm): below it the normal equations are singular in
#: double precision and energies overflow.
MIN_SIGMA_FRACTION = 1e-3
#: Range of a 2D click's robust ``loss_scale`` (in sigmas; the default is 3): at 1e-300
#: its square was 0 and every robust energy infinite, with numpy's warnings printed.
MIN_LOSS_SCALE = 1e-3
MAX_LOSS_SCALE = 1e6
#: Largest magnitude of a coordinate in metres (3D targets, distances) or pixels.
MAX_COORDINATE = 1e6
#: Largest body-point offset from its bone (metres).
MAX_OFFSET = 10.0
#: Largest magnitude of an entry of a stored pose vector (metres, radians).
MAX_POSE_VALUE = 1e4
#: Most constraints in one constraint set (a photo has tens; a sketch adds a few): past
#: it the solver's per-constraint work (validation, compiling the problem) alone would
#: outlast any time cap (20,000 point2d constraints took 13.6 s against a 5 s cap).
MAX_CONSTRAINTS = 5_000
#: Most photos in one JSON session (a JSON session is rewritten whole on every save).
MAX_SESSION_ITEMS = 10_000
#: Most photos in one session store (SQLite, one row per photo: a photo's update costs
#: the same at any size, ``posetrace bench session``).
MAX_STORE_ITEMS = 1_000_000
#: Longest image path stored in a session (characters), and longest path component
#: (bytes in UTF-8, what file systems allow).
MAX_PATH_CHARS = 4096
MAX_NAME_BYTES = 255

# --- motion capture ---------------------------------------------------------------------
#: Largest motion-capture file or archive member read (bytes, uncompressed).
MAX_MOCAP_BYTES = 128 * 2**20
#: Most members of an archive (files and folders).
MAX_ARCHIVE_MEMBERS = 10_000
#: Most bytes an archive may hold in all (uncompressed; the CMU database: about 1 GB).
MAX_ARCHIVE_BYTES = 8 * 2**30
#: Most joints of a BVH hierarchy or bones of an ASF skeleton.
MAX_JOINTS = 1000
#: Most frames a BVH may declare.
MAX_FRAMES = 10_000_000
#: Largest magnitude of a BVH number (OFFSET, channel values: units or degrees).
MAX_BVH_VALUE = 1e7
#: Frame time (seconds) range of a BVH: 10 kHz to 0.1 Hz.
MIN_FRAME_TIME = 1e-4
MAX_FRAME_TIME = 10.0
#: ASF ``:units length`` range (CMU: 0.45; metres per unit = 0.0254 / length).
MIN_ASF_LENGTH_UNIT = 1e-4
MAX_ASF_LENGTH_UNIT = 1e4
#: Largest ASF bone length or position (in ASF units).
MAX_ASF_LENGTH = 1e6

# --- model and pose-database files (.npz) ------------------------------------------------
#: Largest array read from an .npz (bytes, uncompressed).
MAX_ARRAY_BYTES = 2 * 2**30
#: Most arrays in one .npz.
MAX_NPZ_MEMBERS = 1000
#: Highest compression ratio accepted for an array above :data:`RATIO_CHECK_BYTES`
#: (real pose data compresses about 1.1x, index arrays up to about 330x).
MAX_COMPRESSION_RATIO = 500
RATIO_CHECK_BYTES = 64 * 2**20

# --- images --------------------------------------------------------------------------
#: Largest image (declared width x height, read from the header before decoding).
MAX_IMAGE_PIXELS = 100_000_000
#: Largest image file (bytes).
MAX_IMAGE_BYTES = 512 * 2**20
