-- recoil MoCap database, first schema.
-- Units: metres, seconds, kilograms, newtons. Blobs are little-endian f32 arrays, row-major as
-- described per column. Append-only: later changes go in new migration files.

-- A skeleton topology (joint names + parents); bone lengths differ per clip.
CREATE TABLE skeleton_kinds (
    id            INTEGER PRIMARY KEY,
    topology      TEXT    NOT NULL UNIQUE,   -- Skeleton::topology_id()
    joint_count   INTEGER NOT NULL CHECK (joint_count > 0),
    joint_names   TEXT    NOT NULL,          -- JSON array of strings
    parents       TEXT    NOT NULL,          -- JSON array, -1 for the root
    reference     TEXT    NOT NULL,          -- JSON Skeleton of the first clip (metres)
    reference_bvh TEXT    NOT NULL           -- the same as a BVH HIERARCHY block (metres)
);

-- One clip as stored: load options already applied (scaled to metres, leading frames skipped,
-- frame rate overridden).
CREATE TABLE clips (
    id              INTEGER PRIMARY KEY,
    name            TEXT    NOT NULL,
    source_path     TEXT    NOT NULL,
    content_hash    TEXT    NOT NULL UNIQUE,  -- sha256 (hex) of the file's bytes
    skeleton_kind   INTEGER NOT NULL REFERENCES skeleton_kinds(id),
    skeleton        TEXT    NOT NULL,         -- JSON Skeleton of this clip (its own offsets)
    frame_time      REAL    NOT NULL CHECK (frame_time > 0),   -- s
    frame_count     INTEGER NOT NULL CHECK (frame_count > 0),
    scale           REAL    NOT NULL,         -- metres per file unit
    skip_frames     INTEGER NOT NULL DEFAULT 0,
    subject_mass    REAL    NOT NULL,         -- kg
    subject_height  REAL    NOT NULL,         -- m
    motion          TEXT    NOT NULL CHECK (motion IN ('walk', 'run', 'jump')),
    motion_labelled INTEGER NOT NULL CHECK (motion_labelled IN (0, 1)),  -- 1 manifest, 0 detected
    ingested_at     TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))
);
CREATE INDEX clips_by_motion ON clips(motion);
CREATE INDEX clips_by_skeleton ON clips(skeleton_kind);

-- Frames of a clip, struct-of-arrays blobs.
CREATE TABLE frames (
    clip_id          INTEGER PRIMARY KEY REFERENCES clips(id) ON DELETE CASCADE,
    root_translation BLOB NOT NULL,  -- frames × 3 f32 (m)
    rotations        BLOB NOT NULL,  -- frames × joints × 4 f32 (quaternion x y z w, local)
    translations     BLOB            -- frames × joints × 3 f32 (m), NULL when offsets are fixed
);

-- Per-joint angular momentum of a whole clip in the heading frame, every `interval` s from t = 0.
CREATE TABLE clip_momenta (
    clip_id   INTEGER PRIMARY KEY REFERENCES clips(id) ON DELETE CASCADE,
    interval  REAL    NOT NULL,  -- s (1/6)
    samples   INTEGER NOT NULL,
    joints    INTEGER NOT NULL,
    headings  BLOB    NOT NULL,  -- samples × 1 f32: heading yaw (rad) at the sample's frame
    momenta   BLOB    NOT NULL   -- samples × joints × 3 f32 (kg·m²/s, heading frame)
);

-- Perturbation events: where a push lands in a clip, its features, and the momentum samples
-- the retrieval compares (eq. 8).
CREATE TABLE events (
    id          INTEGER PRIMARY KEY,
    clip_id     INTEGER NOT NULL REFERENCES clips(id) ON DELETE CASCADE,
    frame       INTEGER NOT NULL CHECK (frame >= 0),
    motion      TEXT    NOT NULL CHECK (motion IN ('walk', 'run', 'jump')),  -- copy of the clip's
    exertion    TEXT    NOT NULL CHECK (exertion IN ('back', 'waist', 'left_shoulder', 'right_shoulder')),
    strength    TEXT    NOT NULL CHECK (strength IN ('a', 'b', 'c')),
    direction   TEXT    NOT NULL CHECK (direction IN ('front', 'back', 'left', 'right')),
    force_x     REAL    NOT NULL,  -- N, heading frame at the push
    force_y     REAL    NOT NULL,
    force_z     REAL    NOT NULL,
    duration    REAL    NOT NULL,  -- s
    impulse     REAL    NOT NULL,  -- N·s
    labelled    INTEGER NOT NULL CHECK (labelled IN (0, 1)),  -- 1 manifest, 0 detected
    score       REAL,              -- detector score, NULL when labelled
    samples     INTEGER NOT NULL,  -- momentum samples held (≤ 10: fewer when the clip ends)
    momenta     BLOB    NOT NULL   -- samples × joints × 3 f32, every 1/6 s from the push frame
);
-- The paper's two-level organisation: motion type, then force features.
CREATE INDEX events_by_subset ON events(motion, exertion, strength, direction);
CREATE INDEX events_by_clip ON events(clip_id);
