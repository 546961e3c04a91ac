// The JSON writer every --json and every reply of the map service uses.
#include "atnet/io/json.hpp"

#include <gtest/gtest.h>

#include <cstdint>
#include <limits>

namespace {

using atnet::io::Json;

TEST(Json, IntegersAreWrittenAsIntegersAtAnySize) {
  // (A million frames was written "1e+06" when integers went through the double path.)
  Json j;
  j.begin_array().value(1000000).value(std::int64_t{12345678901234}).value(std::size_t{0});
  j.value(-7).value(std::numeric_limits<std::uint64_t>::max()).end_array();
  EXPECT_EQ(j.str(), "[1000000,12345678901234,0,-7,18446744073709551615]");
}

TEST(Json, DoublesRoundTripAndNonFiniteIsNull) {
  Json j;
  j.begin_object().key("a").value(0.1).key("b").value(1e6).key("c").value(std::nan(""));
  j.key("d").value(true).end_object();
  EXPECT_EQ(j.str(), "{\"a\":0.1,\"b\":1e+06,\"c\":null,\"d\":true}");
}

TEST(Json, StringsAreEscaped) {
  Json j;
  j.value(std::string("q\"b\\n\n\x01"));
  EXPECT_EQ(j.str(), "\"q\\\"b\\\\n\\n\\u0001\"");
}

}  // namespace
