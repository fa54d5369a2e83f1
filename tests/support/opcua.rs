//! What the OPC UA tests and the serve benchmark ask every flowtwin server first.

use opcua::client::Session;
use opcua::types::{AttributeId, ReadValueId, TimestampsToReturn, VariableId, Variant};

/// The index of flowtwin's namespace (`urn:flowtwin`) in the server's namespace array.
pub async fn namespace_index(session: &Session) -> Result<u16, String> {
    let values = session
        .read(
            &[ReadValueId {
                node_id: VariableId::Server_NamespaceArray.into(),
                attribute_id: AttributeId::Value as u32,
                ..Default::default()
            }],
            TimestampsToReturn::Neither,
            0.0,
        )
        .await
        .map_err(|e| format!("reading the namespace array: {e}"))?;
    let Some(Some(Variant::Array(array))) = values.first().map(|v| &v.value) else {
        return Err(format!("no namespace array: {values:?}"));
    };
    array
        .values
        .iter()
        .position(|v| matches!(v, Variant::String(s) if s.as_ref() == "urn:flowtwin"))
        .map(|i| i as u16)
        .ok_or_else(|| "urn:flowtwin is not registered".to_owned())
}
