-- Simulated clips name the base capture they were made from, and events carry a group
-- (base clip + push time) so leave-one-out evaluation can exclude every variant of one push.

ALTER TABLE clips ADD COLUMN source TEXT;  -- base clip (manifest `source`), NULL for captures

ALTER TABLE events ADD COLUMN grp TEXT NOT NULL DEFAULT '';
-- Events written before this migration: their own clip and push time.
UPDATE events SET grp = (
    SELECT c.name || '@' || printf('%.3f', events.frame * c.frame_time)
    FROM clips c WHERE c.id = events.clip_id
) WHERE grp = '';

CREATE INDEX events_by_group ON events(grp);
