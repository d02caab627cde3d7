-- Ingest replaces the older version of a file whose content changed: look clips up by path.
CREATE INDEX clips_by_path ON clips(source_path);
