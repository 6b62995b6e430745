"""Developer tools: schema plugin regeneration (:mod:`.genschema`) and the Markdown
schema reference (:mod:`.schemadoc`)."""
