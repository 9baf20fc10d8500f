# Pairing of free-running stereo buffers by sensor timestamp (shared by libcamera and V4L2).
fathom_module(NAME fathom_drivers_pairing SOURCES timestamp_pairer.cc)

fathom_test(NAME timestamp_pairer_test SOURCES timestamp_pairer_test.cc
            DEPS fathom_drivers_pairing)
