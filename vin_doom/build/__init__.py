"""The build stage: plans become scenes (vin build-wads), with previews and plan inspection."""
