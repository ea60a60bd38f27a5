// doctest entry point of the sphflume C++ unit tests (run through CTest).
#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <doctest/doctest.h>
