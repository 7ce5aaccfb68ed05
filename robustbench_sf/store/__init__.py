"""The results store: episode records on disk, the current checkpoint, the manifest, claims."""
