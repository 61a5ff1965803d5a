"""log.mcap in one home: its topics and schemas (schema), the step messages' protobuf layout (codec), the
reader (reader), the writer (writer) and its fast record writer (bulk), the JSON topics' templates and the
Foxglove scene; and the logged runs a spec can step at or replay (robot_runs)."""
