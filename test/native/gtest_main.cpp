// The main of every GoogleTest suite of test/native/, in both builds: CMake
// compiles it into each suite, and PlatformIO compiles the .cpp files of a
// suite's parent folders into the suite (its googletest package has no main).
#include <gtest/gtest.h>

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
