-- What a simulated push did to the body (sway, step, stumble, fall), from the manifest's clip
-- entry; NULL for captures, detected events and older simulated sets.
ALTER TABLE events ADD COLUMN outcome TEXT;
