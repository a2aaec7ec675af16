"""Pictures people look at instead of reading numbers: contact sheets, clouds, charts."""
