# Browser tests of the phone viewer (Playwright driving Debian's chromium), see viewer.test.mjs.
