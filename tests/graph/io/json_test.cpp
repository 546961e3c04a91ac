// The JSON writer every --json and every reply of the map service uses.
#include "atnet/io/json.hpp"

#include <gtest/gtest.h>

#include <cstdint>
#include <limits>
#include <nlohmann/json.hpp>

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

TEST(Json, TextIsAlwaysValidUtf8) {
  // Well-formed sequences pass unchanged (θ, ⊕, an emoji); bytes that are not UTF-8 (Latin-1 é,
  // a stray continuation, an overlong '/', a surrogate, a sequence cut short) become U+FFFD.
  Json j;
  j.begin_array().value(std::string("\xCE\xB8 \xE2\x8A\x95 \xF0\x9F\x99\x82"));
  j.value(std::string("caf\xE9")).value(std::string("\x80")).value(std::string("\xC0\xAF"));
  j.value(std::string("\xED\xA0\x80")).value(std::string("\xE2\x8A")).end_array();
  EXPECT_EQ(j.str(),
            "[\"\xCE\xB8 \xE2\x8A\x95 \xF0\x9F\x99\x82\",\"caf\xEF\xBF\xBD\",\"\xEF\xBF\xBD\","
            "\"\xEF\xBF\xBD\xEF\xBF\xBD\",\"\xEF\xBF\xBD\xEF\xBF\xBD\xEF\xBF\xBD\",\"\xEF\xBF\xBD\xEF\xBF\xBD\"]");
  // and a strict parser takes it
  EXPECT_FALSE(nlohmann::json::parse(j.str(), nullptr, false).is_discarded());
}

}  // namespace
