# Service tests: sessions directly, the server through an in-process channel.
