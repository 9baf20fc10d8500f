# The phone viewer: bundled by esbuild (npm) into build/ui_web, served by fathomd.
